"""Device interfaces (typing.Protocol), the plugin registry and the built-in drivers."""
