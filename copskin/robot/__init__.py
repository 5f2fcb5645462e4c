"""The Allegro hand with XELA skins as a MuJoCo model (built in Python), and its canonical names.

Heavy dependency (mujoco) is imported inside the functions that need it.
"""
