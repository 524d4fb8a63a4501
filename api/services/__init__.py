"""What the routes call: one module per resource, plus the fleet simulator, its runtime and the training worker."""
