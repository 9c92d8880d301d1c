"""What users do with trained policies and finished runs: evaluate, render, plot."""
