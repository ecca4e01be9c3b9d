"""Examples: a user's own motion, brought through the public API (`docs/your_own_motion.md`)."""
