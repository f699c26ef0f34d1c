"""The embedded ObjectNav simulator: houses, renderer, navigation, episodes (Habitat conventions)."""
