"""The simulated parking world: scene (scene.py), rover interface and simulator (robot.py), sensors (sensors.py),
sensor fusion (fusion.py, with the filter in ukf.py), the engine binding programs to it (engine.py, session.py), expert demonstrations (expert.py).

Submodules are imported where they are used: filterpy (and with it scipy.stats) costs about a second to import.
"""
