"""Multi-chart structure: landmarks, triplets, rigidity, normalisation, reconstruction."""
