"""The world running, with no RL API: pymunk physics, obstacle motion, sensing, the
ground-truth metrics, and drawing (which reads state and changes nothing)."""
