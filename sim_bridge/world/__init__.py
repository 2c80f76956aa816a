"""World: ground-target motion scripts, wind, target-detection sensor."""
