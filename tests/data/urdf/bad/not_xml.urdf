This is not a URDF file, nor XML at all: it is plain text.

robot arm7
  link base_link
  joint joint1 revolute base_link -> link1

A URDF loader must refuse it with an error that names this file.
