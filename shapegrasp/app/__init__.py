"""The top layer, which uses the services: the command line, the demo, the REST client and
the bench driver."""
