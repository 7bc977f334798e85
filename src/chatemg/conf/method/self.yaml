# Train on the support set alone.
name: self
