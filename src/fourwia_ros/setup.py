from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'fourwia_ros'


def config_files():
    """Install config/** (parameter files, the Fast DDS profiles) under share/<pkg>/config,
    keeping sub-folders."""
    out = []
    for path in sorted(glob('config/**/*.yaml', recursive=True)
                       + glob('config/**/*.xml', recursive=True)):
        out.append((os.path.join('share', package_name, os.path.dirname(path)), [path]))
    return out


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ] + config_files(),
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='fourwia maintainers',
    maintainer_email='fourwia@example.com',
    description='See package.xml.',
    license='Apache-2.0',
    tests_require=['pytest'],
)
