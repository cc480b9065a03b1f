"""Single-shooting simulation of a plan with its sensitivities Θ and their z-derivatives."""
