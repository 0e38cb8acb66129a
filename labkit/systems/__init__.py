"""The system seam: what every generic part of labkit needs to know about a controlled system.

One job: describe a controlled mechanical system so that the engine (:mod:`labkit.simulate`),
the design functions (:mod:`labkit.design`), the closed-loop evaluation
(:mod:`labkit.closedloop`), the plants of the simulated rig, the explorer and the plots work on
it without assuming the handout's single pendulum. A system is a frozen description plus plain
functions of ``(params, ...)``; it holds no state. ``labkit.systems.single.SINGLE`` is the
handout's pendulum; ``labkit.systems.double`` (handout section 4) is the double pendulum.

Interface (the contract each system module fills in)
----------------------------------------------------
name : str
    What to call it in messages, e.g. ``"rotary pendulum"``.
state_names, state_units : tuple of str
    Names (DataFrame columns) and SI units of the state, e.g. ``("theta1", ...)``, ``("rad", ...)``.
wrapped : tuple of bool
    Which state components are angles whose deviation from an equilibrium is wrapped to
    (-pi, pi] by a controller.
equilibria : mapping str -> state
    Named equilibria, e.g. ``{"down": [0, 0, 0, 0], "up": [0, pi, 0, 0]}``.
input_name, input_unit : str
    The model's input (``"tau"``, ``"N m"``); ``voltage_gain(params)`` maps the computer output
    in V to it (``tau = Km u``).
dynamics(params, x, tau) -> x_dot
    Nonlinear dynamics, NumPy, vectorised over leading batch axes of ``x``.
linearize(params, about, input) -> (A, B)
    Analytic linearization about a named equilibrium, in the deviation from it; ``input`` is
    ``"torque"`` or ``"voltage"``.
energy(params, x) -> E
    Total mechanical energy in J (for conservation tests), or None.
plant(params) -> labkit.simulate.Plant
    The compiled plant for the engine, with the computer output ``u`` in V as input.
gain_names : tuple of str
    Rig gain names in state order (``("Kp1", "Kp2", "Kd1", "Kd2")`` for the single pendulum).
params_type : type
    The parameter dataclass the functions take.
"""
