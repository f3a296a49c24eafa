"""The validation cases, in suite order."""
