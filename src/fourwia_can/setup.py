from setuptools import find_packages, setup

package_name = 'fourwia_can'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['fourwia.dbc']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml', package_name + '/fourwia.dbc']),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='fourwia maintainers',
    maintainer_email='fourwia@example.com',
    description='See package.xml.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'can_bridge_node = fourwia_can.can_bridge_node:main',
        ],
    },
)
