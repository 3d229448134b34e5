"""The paper's experiments: scenario definitions and the one-command reproduction."""
