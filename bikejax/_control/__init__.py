"""Control of the bicycle: LQR and controllability (linear), controllers as parts of a
composed bicycle (`controller` slot), and design through nonlinear closed-loop runs."""
