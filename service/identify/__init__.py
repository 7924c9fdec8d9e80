"""``skylap identify`` (issue 17): measure the vehicle from a short flight and derive the feedback
law's settings from it.

- :mod:`.excitation`: the flight (a pure controller, fast time or daemon) and its recording;
- :mod:`.fit`: the rate-loop and translation models fitted to it, with confidence intervals;
- :mod:`.margins`: the attitude loop's stability margins on the identified model, and the
  settings (``latency``, ``rate_lag``, ``thrust_lag``, ``horizon``, the drag, ``thrust_at_full``) written
  as a configuration file the service loads.
"""
