"""The processes of a host: the supervisor of `shapegrasp up`, its fork server, the router,
security files and virtual hosts for tests."""
