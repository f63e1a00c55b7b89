"""Model checks: fractal and HRV measures, goodness of fit, posterior-predictive checks, SBC."""
