from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'fourwia_bringup'


def config_files():
    """Install config/** and launch/* under share/<pkg>/, keeping sub-folders (ros2 launch
    finds launch files in share/<pkg>/launch)."""
    out = []
    for path in sorted(glob('config/**/*.yaml', recursive=True) + glob('launch/*.launch.*')):
        out.append((os.path.join('share', package_name, os.path.dirname(path)), [path]))
    return out


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/layouts', glob('layouts/*.json')),
    ] + config_files(),
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='fourwia maintainers',
    maintainer_email='fourwia@example.com',
    description='See package.xml.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'recorder = fourwia_bringup.recorder:main',
            'liveview = fourwia_bringup.liveview:main',
            'lifecycle_manager = fourwia_bringup.lifecycle_manager:main',
            'composed = fourwia_bringup.composed:main',
        ],
    },
)
