"""A fake `stretch_body` for tests without a robot (python/fakes/README.md)."""
