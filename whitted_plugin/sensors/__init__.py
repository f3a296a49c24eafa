"""The project's Mitsuba sensors (Mitsuba 3 has no panoramic camera): :mod:`.equirectangular`."""
