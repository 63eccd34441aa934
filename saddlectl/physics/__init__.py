"""Physics of the trap: paraxial and vectorial fields, particle, gas damping, noise strengths and
technical noise."""
