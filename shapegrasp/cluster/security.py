"""Who may say what on the Zenoh network: roles, the router's access-control list, TLS setup.

Every process joins the router as one role with its own user name and password over TLS.
The router denies by default and allows each role only the key expressions of its job, in
the direction it needs them: a message a role sends is checked on ingress from its link, a
message it receives on egress to it. Allow-listing matters: a deny rule on
`shapegrasp/robot/**` would not stop a query on `shapegrasp/**`, which also reaches the robot.

`write_secure_setup(out, ["router.lab"])` makes a CA, the router's certificate, a password per
role, the router's configuration and one client configuration per role::

    shapegrasp secure-setup deploy/secure/generated --router router.lab --router 10.0.0.1
    shapegrasp router --zenoh-config deploy/secure/generated/router.json5
    shapegrasp worker planner --zenoh-config deploy/secure/generated/planner.json5
"""

from __future__ import annotations

import json
import os
import secrets
import subprocess
import tempfile
from dataclasses import dataclass
from ipaddress import ip_address
from pathlib import Path

from shapegrasp.platform import keys
from shapegrasp.platform.errors import InvalidRequest
from shapegrasp.ros2.names import ADMIN_SPACE, ROS_TOPICS


@dataclass(frozen=True)
class Role:
    """What one identity may do: the keys it queries, answers, publishes and subscribes to."""

    queries: tuple[str, ...] = ()
    answers: tuple[str, ...] = ()
    publishes: tuple[str, ...] = ()
    subscribes: tuple[str, ...] = ()


ROS_PUBLISHER = "orchestrator"
ROS_SUBSCRIBERS = ("operator",)
"""who speaks and who hears a run's ROS 2 topics (`shapegrasp.ros2.names`), in any domain"""
ROS_GRAPH = f"{ADMIN_SPACE}/**"
ROS_KEYS = tuple(topic.key("*") for topic in ROS_TOPICS)


def role(name: str) -> Role:
    """A role's rights, read off the operations and topics of `shapegrasp.platform.keys` and
    the ROS 2 topics of `shapegrasp.ros2.names`."""
    ops = [op for op in keys.OPERATIONS if op is not keys.INFO]  # membership: `_membership`
    return Role(
        queries=tuple(op.pattern for op in ops if name in op.callers),
        answers=tuple(op.pattern for op in ops if name in op.servers),
        publishes=tuple(t.pattern for t in keys.TOPICS if t.publisher == name)
        + (ROS_KEYS if name == ROS_PUBLISHER else ()),
        subscribes=tuple(t.pattern for t in keys.TOPICS if name in t.subscribers)
        + (ROS_KEYS if name in ROS_SUBSCRIBERS else ()),
    )


ROLES: dict[str, Role] = {name: role(name) for name in keys.ROLES}

LIVELINESS_LOOKUPS = ["liveliness_query", "declare_liveliness_subscriber"]


def _membership(name: str) -> list[dict[str, object]]:
    """Every role announces itself and answers `info` under its own name only, and may list
    every member and ask any of them for `info`."""
    alive, info = keys.alive(name, "*"), keys.INFO.at(service=name)
    everyone_alive, everyone_info = keys.alive("*", "*"), keys.INFO.pattern
    return [
        _rule(f"{name} announces itself", "ingress", ["liveliness_token"], (alive,)),
        _rule(f"{name} answers info", "ingress", ["declare_queryable", "reply"], (info,)),
        _rule(f"{name} lists members", "ingress", LIVELINESS_LOOKUPS, (everyone_alive,)),
        _rule(f"{name} asks info", "ingress", ["query"], (everyone_info,)),
        _rule(
            f"{name} sees members",
            "egress",
            ["liveliness_token", *LIVELINESS_LOOKUPS],
            (everyone_alive,),
        ),
        _rule(
            f"{name} is asked and told info",
            "egress",
            ["query", "reply", "declare_queryable"],
            (everyone_info,),
        ),
    ]


def _rule(
    rule_id: str, flow: str, messages: list[str], key_exprs: tuple[str, ...]
) -> dict[str, object]:
    return {
        "id": rule_id,
        "permission": "allow",
        "flows": [flow],
        "messages": messages,
        "key_exprs": list(key_exprs),
    }


def _ros_graph(name: str) -> list[dict[str, object]]:
    """rmw_zenoh's liveliness tokens: the ROS 2 publisher announces its node and publishers;
    a subscriber (RViz as `operator`) announces its own and sees everyone's."""
    if name == ROS_PUBLISHER:
        return [_rule(f"{name} announces ROS 2", "ingress", ["liveliness_token"], (ROS_GRAPH,))]
    if name in ROS_SUBSCRIBERS:
        messages = ["liveliness_token", *LIVELINESS_LOOKUPS]
        return [
            _rule(f"{name} joins the ROS 2 graph", "ingress", messages, (ROS_GRAPH,)),
            _rule(f"{name} sees the ROS 2 graph", "egress", messages, (ROS_GRAPH,)),
        ]
    return []


def _role_rules(name: str, role: Role) -> list[dict[str, object]]:
    """A role's sent messages are checked on ingress from its link, received ones on egress."""
    rules = _membership(name) + _ros_graph(name)
    if role.queries:
        rules += [
            _rule(f"{name} queries", "ingress", ["query"], role.queries),
            _rule(f"{name} gets replies", "egress", ["reply", "declare_queryable"], role.queries),
        ]
    if role.answers:
        rules += [
            _rule(f"{name} answers", "ingress", ["declare_queryable", "reply"], role.answers),
            _rule(f"{name} is queried", "egress", ["query"], role.answers),
        ]
    if role.publishes:
        rules += [
            _rule(f"{name} publishes", "ingress", ["put", "delete"], role.publishes),
            _rule(f"{name} sees subscribers", "egress", ["declare_subscriber"], role.publishes),
        ]
    if role.subscribes:
        rules += [
            _rule(f"{name} subscribes", "ingress", ["declare_subscriber"], role.subscribes),
            _rule(f"{name} receives", "egress", ["put", "delete"], role.subscribes),
        ]
    return rules


def access_control(roles: dict[str, Role] = ROLES) -> dict[str, object]:
    """The router's `access_control` section: deny by default, each role its own allow rules."""
    rules, subjects, policies = [], [], []
    for name, role in roles.items():
        own = _role_rules(name, role)
        rules += own
        subjects.append({"id": name, "usernames": [name]})
        policies.append({"rules": [r["id"] for r in own], "subjects": [name]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def _openssl(*arguments: str) -> None:
    try:
        subprocess.run(["openssl", *arguments], check=True, capture_output=True, text=True)
    except FileNotFoundError:
        raise InvalidRequest("secure-setup needs the openssl command") from None
    except subprocess.CalledProcessError as error:
        raise InvalidRequest(f"openssl {arguments[0]} failed: {error.stderr.strip()}") from None


def _ip_version(name: str) -> int | None:
    """4 or 6 for an IP address, None for a DNS name."""
    try:
        return ip_address(name).version
    except ValueError:
        return None


def _subject_alt_names(names: list[str]) -> str:
    entries = [f"IP:{name}" if _ip_version(name) else f"DNS:{name}" for name in names]
    return "subjectAltName=" + ",".join(entries)


def _write_private(path: Path, text: str) -> Path:
    """Write `text` to a file only its owner can read, from the moment it exists."""
    path.unlink(missing_ok=True)
    with os.fdopen(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600), "w") as file:
        file.write(text)
    return path


def _write_config(path: Path, header: str, config: dict[str, object]) -> Path:
    return _write_private(path, f"// {header}\n" + json.dumps(config, indent=2) + "\n")


def _endpoint(name: str, port: int) -> str:
    """`tls/host:port`, with an IPv6 address in brackets."""
    return f"tls/[{name}]:{port}" if _ip_version(name) == 6 else f"tls/{name}:{port}"


def write_secure_setup(
    out: Path, router_names: list[str], port: int = 7447, days: int = 825
) -> dict[str, Path]:
    """Write the CA, the router's TLS identity, one password per role and every config.

    `router_names` are the DNS names and IP addresses clients use to reach the router; its
    certificate is valid for each. Returns the written configurations by role (and `router`).
    """
    if not router_names:
        raise InvalidRequest("secure-setup needs at least one --router name or address")
    out = out.resolve()
    out.mkdir(mode=0o700, parents=True, exist_ok=True)
    ca_key, ca, key, cert = (out / n for n in ("ca.key", "ca.pem", "router.key", "router.pem"))
    curve = ("-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes")
    days_valid = ("-days", str(days))
    _openssl(
        "req",
        "-x509",
        *curve,
        *days_valid,
        "-subj",
        "/CN=shapegrasp-ca",
        "-keyout",
        str(ca_key),
        "-out",
        str(ca),
    )
    with tempfile.TemporaryDirectory() as scratch:
        request, extensions = Path(scratch, "router.csr"), Path(scratch, "router.ext")
        extensions.write_text(_subject_alt_names(router_names) + "\n")
        _openssl(
            "req",
            *curve,
            "-subj",
            f"/CN={router_names[0]}",
            "-keyout",
            str(key),
            "-out",
            str(request),
        )
        _openssl(
            "x509",
            "-req",
            "-in",
            str(request),
            "-CA",
            str(ca),
            "-CAkey",
            str(ca_key),
            "-set_serial",
            str(secrets.randbits(63)),
            *days_valid,
            "-extfile",
            str(extensions),
            "-out",
            str(cert),
        )
    for secret in (ca_key, key):
        secret.chmod(0o600)
    passwords = {role: secrets.token_urlsafe(18) for role in ROLES}
    users = out / "users.txt"
    _write_private(users, "".join(f"{role}:{password}\n" for role, password in passwords.items()))
    written = {
        "router": _write_config(
            out / "router.json5",
            "shapegrasp router: TLS, users, ACL",
            {
                "mode": "router",
                "listen": {"endpoints": [f"tls/0.0.0.0:{port}"]},
                "scouting": {"multicast": {"enabled": False}},
                "transport": {
                    "link": {
                        "tls": {
                            "root_ca_certificate": str(ca),
                            "listen_private_key": str(key),
                            "listen_certificate": str(cert),
                        }
                    },
                    "auth": {"usrpwd": {"dictionary_file": str(users)}},
                },
                "access_control": access_control(),
            },
        )
    }
    for role, password in passwords.items():
        written[role] = _write_config(
            out / f"{role}.json5",
            f"a {role} joining the router",
            {
                "mode": "client",
                "connect": {"endpoints": [_endpoint(name, port) for name in router_names]},
                "scouting": {"multicast": {"enabled": False}},
                "transport": {
                    "link": {"tls": {"root_ca_certificate": str(ca)}},
                    "auth": {"usrpwd": {"user": role, "password": password}},
                },
            },
        )
    return written
