"""Surface models registered as Mitsuba BSDF plugins."""
