"""The data model: what a scenario file says, as frozen dataclasses, and the plane geometry it uses."""
