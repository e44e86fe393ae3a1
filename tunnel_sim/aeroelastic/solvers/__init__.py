"""The answers the theory gives: the flutter crossing (flutter) and the critical root followed across speeds
(root_tracking), the limit cycle by marching (lco), and the whole theoretical data set (theory)."""

__all__: list[str] = []
