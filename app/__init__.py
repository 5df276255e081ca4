"""The dmc mission planner's dashboard: a viser web app over the dmc library's public API."""
