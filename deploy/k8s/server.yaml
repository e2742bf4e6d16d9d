# comvs-server: exactly ONE replica. The job store is SQLite (a single writer) in the data
# volume, so this is a StatefulSet of 1 with a ReadWriteOnce volume: an update stops the old
# pod before the new one starts, and two servers never share the database. Do not scale it:
# for several replicas the store must be PostgreSQL (../k8s-postgres/).
apiVersion: v1
kind: Service
metadata:
  name: comvs-server
  labels:
    app.kubernetes.io/name: comvs
    app.kubernetes.io/component: server
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: comvs
    app.kubernetes.io/component: server
  ports:
    - name: http
      port: 8080
      targetPort: http
---
# Governing (headless) Service of the StatefulSet.
apiVersion: v1
kind: Service
metadata:
  name: comvs-server-headless
  labels:
    app.kubernetes.io/name: comvs
    app.kubernetes.io/component: server
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: comvs
    app.kubernetes.io/component: server
  ports:
    - name: http
      port: 8080
      targetPort: http
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: comvs-server
  labels:
    app.kubernetes.io/name: comvs
    app.kubernetes.io/component: server
spec:
  replicas: 1 # must stay 1 (SQLite)
  serviceName: comvs-server-headless
  selector:
    matchLabels:
      app.kubernetes.io/name: comvs
      app.kubernetes.io/component: server
  updateStrategy:
    type: RollingUpdate
  template:
    metadata:
      labels:
        app.kubernetes.io/name: comvs
        app.kubernetes.io/component: server
    spec:
      enableServiceLinks: false
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        fsGroupChangePolicy: OnRootMismatch
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: server
          # Built with: docker build -f deploy/Containerfile --target server .
          image: registry.example.com/comvs/comvs-server:0.1.0
          imagePullPolicy: IfNotPresent
          envFrom:
            - configMapRef:
                name: comvs-server-config
          env:
            - name: COMVS_CLIENT_TOKEN
              valueFrom:
                secretKeyRef:
                  name: comvs-tokens
                  key: client-token
            - name: COMVS_WORKER_TOKEN
              valueFrom:
                secretKeyRef:
                  name: comvs-tokens
                  key: worker-token
          ports:
            - name: http
              containerPort: 8080
          readinessProbe:
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 3
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            initialDelaySeconds: 10
            periodSeconds: 20
            timeoutSeconds: 5
            failureThreshold: 3
          resources:
            requests:
              cpu: 500m
              memory: 256Mi
            limits:
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: [ALL]
          volumeMounts:
            - name: data
              mountPath: /data
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: tmp
          emptyDir: {}
  volumeClaimTemplates:
    - metadata:
        name: data
        labels:
          app.kubernetes.io/name: comvs
          app.kubernetes.io/component: server
      spec:
        accessModes: [ReadWriteOnce]
        # Uploaded captures and every job's artifacts live here: size for your jobs.
        resources:
          requests:
            storage: 200Gi
