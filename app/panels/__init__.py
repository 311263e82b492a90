"""The docked panels. Each takes the AppState (and the Controller where it asks for work) in
its constructor, subscribes to the state's signals and draws what core objects computed."""
