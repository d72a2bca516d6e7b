"""The operator scene's look: sizes (m) and colours (RGB) of what it draws, in one place."""

import math

# Drawing constants (m) -------------------------------------------------------------------------------------
DECK_Z = 0.08          # hull height above the water
TUG_Z = 0.05           # tug gizmos / tug frames sit at this height (children are placed relative to it)
BOAT_LEN, BOAT_W, BOAT_H = 0.14, 0.07, 0.05
BAR_MAX = 0.35         # thrust bar length at u_max
BAR_W = 0.03
CAP_Z = DECK_Z + 0.01  # capability curves and wrench arrows float just above the deck

COL_HULL = (150, 110, 70)
COL_WATER = (0, 106, 189)  # as the lit water plane drew it before it became the grid's plane colour
COL_OUTLINE = (60, 40, 20)
COL_BOAT = (245, 200, 40)
COL_GREY = (150, 150, 150)
COL_BAR = (0, 240, 255)
COL_SAT = (230, 30, 30)
COL_PATH = (40, 90, 220)
COL_TRAIL = (250, 250, 250)
COL_GOAL = (40, 200, 90)
COL_DESIRED = (120, 120, 255)
COL_CAP = (90, 200, 255)   # sky blue: not the goal ghost's green (the legend names each colour)
COL_WORST = (255, 165, 0)
COL_WORST_BAD = (230, 30, 30)
COL_WCMD = (255, 60, 200)
COL_WALLOC = (255, 255, 255)
COL_ENV = (0, 150, 136)     # teal: the estimated environmental load (current and wind)
COL_ROUTE = (0, 229, 255)   # cyan: the route under way (as the dashboard's position plot draws it)

# Gizmos (m): the tug gizmos' size, and the goal gizmo's, which sits beside the goal (never on the tugs).
TUG_GIZMO = 0.22
GOAL_GIZMO_MIN = 0.3       # the goal gizmo is max(this, 0.6 x the hull's radius)
#: Directions (world, rad) the goal gizmo may sit in from the goal, in order of preference: east first (to the
#: right of the barge in the opening view, ahead of its bow at heading 0).
GOAL_HANDLE_DIRS = tuple(math.radians(a) for a in (0, 180, 90, -90, 45, -45, 135, -135))
