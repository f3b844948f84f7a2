"""A mission as the user gives it: the settings (schema and loader), the mission's inputs loaded and checked against each other, the project file's template, what `mmsqa info` shows, provenance."""
