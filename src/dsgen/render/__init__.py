"""The renderer side: the only part of dsgen that imports mitsuba and drjit."""
