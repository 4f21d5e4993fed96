"""The physically grounded simulator: the embedded default hardware of ActiveVital.

One scenario (:mod:`.scenario`, a JSON document) becomes a :class:`~.world.World`, a deterministic
function of time with exact ground truth; the radar (:mod:`.radar`), camera (:mod:`.camera`) and arm
(:mod:`.arm`) simulators observe that World at their own sensor times and poses, which is how the
``sim`` drivers of the services use them (architecture rule 5). The torso geometry is in :mod:`.body`,
the breathing and heartbeat generators in :mod:`.waveforms`, poses in :mod:`.geometry`.

Every module docstring says which facts come from the paper [P], from a cited source [S] or the
dsp-and-sim.md checks [V], and which are our assumptions [A]. Pure numpy/scipy/pydantic (and OpenCV for
drawing the colour image); no transport.
"""
