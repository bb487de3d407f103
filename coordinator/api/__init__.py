"""REST API routes, one APIRouter per resource."""
