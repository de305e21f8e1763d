"""The slave companion computer: relays the master's checked commands, runs no inference."""
