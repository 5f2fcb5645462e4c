"""Physics backends and simulated touch (CoP from MuJoCo contact sensors)."""
