"""render: the camchain simulator (tether shapes, pyrender scene, turbid-water model).

Imports camchain's data model; camchain's core never imports render.
"""

import os

# Headless rendering: pyrender must see the platform before PyOpenGL is first imported.
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
