"""What ROS users look at: the house as a map, the robot and appliances as markers, a frame.

Grid cell (x, y) is the square [x, x+1) x [y, y+1) metres of the ``kitchen_map`` frame, so
RViz shows the map, the markers and the pose (``/kitchen/pose`` is in cells) together.
"""

from geometry_msgs.msg import Point, Pose, Quaternion, Vector3
from nav_msgs.msg import MapMetaData, OccupancyGrid
from sensor_msgs.msg import Image
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from kitchen_sim.render import COLOURS, ROBOT
from kitchen_sim.vocabulary import FLOOR, WALL

FRAME = 'kitchen_map'
MAP_TOPIC = 'map'            # nav_msgs/OccupancyGrid, transient-local
APPLIANCES_TOPIC = 'appliances'  # visualization_msgs/MarkerArray, transient-local
ROBOT_TOPIC = 'robot_marker'  # visualization_msgs/MarkerArray, after every step
IMAGE_TOPIC = 'image'        # sensor_msgs/Image (rgb8), when publish_image is true
# occupancy: floor free, walls occupied, appliances in between (an obstacle one can use)
OCCUPANCY = {FLOOR: 0, WALL: 100}
APPLIANCE_OCCUPANCY = 60


def _header(stamp=None) -> Header:
    header = Header(frame_id=FRAME)
    if stamp is not None:
        header.stamp = stamp
    return header


def occupancy_grid(layout, stamp=None) -> OccupancyGrid:
    """The house, one cell per metre, row-major from (0, 0) as ``OccupancyGrid`` wants."""
    data = [OCCUPANCY.get(kind, APPLIANCE_OCCUPANCY) for row in layout.kinds for kind in row]
    info = MapMetaData(resolution=1.0, width=layout.width, height=layout.height,
                       origin=Pose(orientation=Quaternion(w=1.0)))
    return OccupancyGrid(header=_header(stamp), info=info, data=data)


def _colour(rgb, alpha=1.0) -> ColorRGBA:
    return ColorRGBA(r=rgb[0] / 255, g=rgb[1] / 255, b=rgb[2] / 255, a=alpha)


def _centre(x, y, z=0.0) -> Pose:
    return Pose(position=Point(x=x + 0.5, y=y + 0.5, z=z), orientation=Quaternion(w=1.0))


def appliance_markers(layout, stamp=None) -> list:
    """A cube and a label per appliance cell (ids from 1; namespace ``appliances``)."""
    markers = []
    for y, row in enumerate(layout.kinds):
        for x, kind in enumerate(row):
            if kind in (FLOOR, WALL):
                continue
            index = len(markers) // 2 + 1
            markers.append(Marker(header=_header(stamp), ns='appliances', id=index,
                                  type=Marker.CUBE, action=Marker.ADD, pose=_centre(x, y, 0.4),
                                  scale=Vector3(x=0.9, y=0.9, z=0.8),
                                  color=_colour(COLOURS[kind])))
            markers.append(Marker(header=_header(stamp), ns='labels', id=index,
                                  type=Marker.TEXT_VIEW_FACING, action=Marker.ADD,
                                  pose=_centre(x, y, 1.1), scale=Vector3(z=0.35),
                                  color=_colour((255, 255, 255)), text=kind))
    return markers


def robot_marker(cell, stamp=None) -> Marker:
    """The robot as a sphere on its cell (namespace ``robot``, id 0)."""
    return Marker(header=_header(stamp), ns='robot', id=0, type=Marker.SPHERE,
                  action=Marker.ADD, pose=_centre(cell[0], cell[1], 0.4),
                  scale=Vector3(x=0.7, y=0.7, z=0.7), color=_colour(ROBOT))


def appliance_array(layout, stamp=None) -> MarkerArray:
    """Every appliance with its label."""
    return MarkerArray(markers=appliance_markers(layout, stamp))


def robot_array(cell, stamp=None) -> MarkerArray:
    """The robot alone (RViz keeps the appliances: markers update by namespace and id)."""
    return MarkerArray(markers=[robot_marker(cell, stamp)])


def image_message(rgb, stamp=None) -> Image:
    """An (H, W, 3) uint8 array as an ``rgb8`` ``sensor_msgs/Image``."""
    height, width, _ = rgb.shape
    return Image(header=_header(stamp), height=height, width=width, encoding='rgb8',
                 is_bigendian=0, step=3 * width, data=rgb.tobytes())
