"""Peers side by side (``cosim bench --peers``): the same equations integrated by other tools.

* :mod:`~cosim.analysis.peers.common` -- the cases, one run's record, the error measures, the DAE
  through the generated Python model, the speed ratio at a matched error;
* :mod:`~cosim.analysis.peers.scipy_ivp` -- SciPy ``solve_ivp`` (BDF, Radau, LSODA);
* :mod:`~cosim.analysis.peers.casadi_idas` -- CasADi's IDAS on the residual rebuilt in CasADi SX;
* :mod:`~cosim.analysis.peers.fmpy_cvode` -- FMPy's CVode on the exported Model Exchange FMU;
* :mod:`~cosim.analysis.peers.fonsim_net` -- FONSIM on the oscillator's pneumatic network;
* :mod:`~cosim.analysis.peers.runner` -- the work-precision sweep over all of them.

Each optional peer (casadi, fonsim, fmpy) is imported only when it runs (``pip install
cosim-softrobot[peers]``); a missing one is skipped with a line saying so.
"""
