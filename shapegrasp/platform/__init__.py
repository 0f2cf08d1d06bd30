"""Messaging and process life: transport, the key table, service runtime, settings, errors, logs."""
