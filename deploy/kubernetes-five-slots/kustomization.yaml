# 10 worker pods of 5 slots each (50 islands at once), instead of the base's 1-slot pods:
#   kubectl apply -k deploy/kubernetes-five-slots
# Copy it to size pods your own way: --slots (args index 6), the CPUs (one per slot) and
# the memory go together.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../kubernetes
replicas:
  - name: worker
    count: 10
patches:
  - target:
      kind: Deployment
      name: worker
    patch: |-
      - op: test
        path: /spec/template/spec/containers/0/args/5
        value: --slots
      - op: replace
        path: /spec/template/spec/containers/0/args/6
        value: "5"
      - op: replace
        path: /spec/template/spec/containers/0/resources
        value:
          requests:
            cpu: "5"
            memory: 5Gi
          limits:
            cpu: "5"
            memory: 10Gi
