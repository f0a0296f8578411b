"""Packaging for pip and colcon (ament_python)."""

from setuptools import find_packages, setup

package_name = 'llrr_msgs_py'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    python_requires='>=3.11',
    install_requires=['numpy>=1.26'],
    extras_require={
        'ros': ['ros-jazzy-rclpy[fastrtps]', 'ros-jazzy-common-interfaces'],
    },
    zip_safe=True,
    maintainer='LLRR team',
    maintainer_email='llrr@example.com',
    description='Interface contract of the LLRR digital twin (standard messages only).',
    license='Apache-2.0',
)
