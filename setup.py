"""Maps the user's fixed folder names onto one import namespace, ``fcg``.

``platform/`` -> ``fcg``, ``dataset_tools/`` -> ``fcg.dataset_tools``, ``viewer/`` -> ``fcg.viewer``.
Sub-packages are discovered, so a new folder with an ``__init__.py`` needs no edit here.
"""

from setuptools import find_namespace_packages, setup

ROOTS = {"fcg": "platform", "fcg.dataset_tools": "dataset_tools", "fcg.viewer": "viewer"}

packages = []
for namespace, folder in ROOTS.items():
    packages.append(namespace)
    packages += [f"{namespace}.{sub}" for sub in find_namespace_packages(folder, exclude=["*__pycache__*"])]

setup(
    packages=packages,
    package_dir=ROOTS,
    package_data={"fcg": ["presets/*.yaml"], "fcg.viewer": ["static/*"]},
    include_package_data=True,
)
