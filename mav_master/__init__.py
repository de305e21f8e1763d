"""The master companion computer: estimates both drones, decides for the pair, commands both."""
