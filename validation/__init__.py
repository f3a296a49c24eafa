"""The validation suite: closed-form, Mitsuba and Blender references for the Whitted renderer."""
