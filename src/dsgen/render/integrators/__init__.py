"""dsgen's Mitsuba integrator plugins; importing a module registers its plugin."""
