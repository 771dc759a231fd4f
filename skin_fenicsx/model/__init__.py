"""The model: geometry, damage kinetics, constitutive laws, the weak form and the discrete
problem of a scene."""
