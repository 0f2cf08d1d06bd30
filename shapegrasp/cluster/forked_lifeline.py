"""Imported by the fork server alone, first of `forked.PRELOADED`: the server gets SIGTERM
when the thread that started it ends (the kernel's parent-death signal follows the thread, not
the process), and so when the process that started it dies. Every forked child holds the
server's lifeline pipe open, so without this a supervisor killed outright (SIGKILL) would leave
the server, and so every service, running; with it the server dies, and its children with it."""

from shapegrasp.cluster.forked import die_with_parent

die_with_parent()
