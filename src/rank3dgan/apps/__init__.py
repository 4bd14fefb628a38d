"""Applications of a trained model: generate, edit, transfer, render, export."""
