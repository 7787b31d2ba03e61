"""The Gymnasium layer: environment, scenarios, registration and rendering."""
