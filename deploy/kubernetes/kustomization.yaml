# islandgp on Kubernetes: the Zenoh router, the coordinator (REST API, dashboard, SQLite on
# a PersistentVolumeClaim) and a scalable Deployment of workers, in the namespace islandgp.
#
#   kubectl apply -f deploy/kubernetes/namespace.yaml
#   kubectl -n islandgp create secret generic ...      # the two secrets: secrets.example.yaml
#   kubectl apply -k deploy/kubernetes
#   kubectl -n islandgp scale deployment/worker --replicas=50
#
# The image is islandgp:latest from `make image`; there is no public registry. Either load
# it into every node (kind: `kind load docker-image islandgp:latest`; minikube:
# `minikube image load islandgp:latest`; k3s: `docker save islandgp:latest | sudo k3s ctr
# images import -`), or push it to a registry of your own and point the `images` entry
# below at it:
#   docker tag islandgp:latest registry.example.org/islandgp:0.1.0
#   docker push registry.example.org/islandgp:0.1.0
#   (cd deploy/kubernetes && kustomize edit set image islandgp=registry.example.org/islandgp:0.1.0)
#
# secrets.example.yaml is deliberately not a resource here: `apply -k` must never
# overwrite the real secrets with the placeholders.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: islandgp
resources:
  - namespace.yaml
  - router-deployment.yaml
  - router-service.yaml
  - router-networkpolicy.yaml
  - coordinator-pvc.yaml
  - coordinator-deployment.yaml
  - coordinator-service.yaml
  - worker-deployment.yaml
images:
  - name: islandgp
    newTag: latest
