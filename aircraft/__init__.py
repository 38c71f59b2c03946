"""The JSBSim airframes, one folder each (``<model>/<model>.xml``), installed as the package
``harness.aircraft`` so that a wheel carries them (see ``harness.plants.jsbsim_model``)."""
