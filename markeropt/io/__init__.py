"""Files: scenario files (TOML/JSON), layout files, atomic output, and floor-plan importers."""
